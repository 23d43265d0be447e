"""Drake LeafSystems: each wraps one piece of analysis/ or one hardware port."""
