"""Scenario dataclasses (YAML) and the builders that wire Drake Diagrams."""
