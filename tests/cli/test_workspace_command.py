import json

from dwellcam.cli import main


def test_workspace_command_prints_the_tables_and_writes_figures(tmp_path, capsys):
    png, out = tmp_path / "ws.png", tmp_path / "ws.json"
    assert main(["workspace", "--png", str(png), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "largest certified centred square" in text
    assert "refused" in text
    assert "1386.0" in text  # the paper's effective field of view, recomputed
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    figures = json.loads(out.read_text())
    assert 0 < figures["certified_square_half_width_m"] <= figures["inscribed_square_half_width_m"]
    assert figures["ranges"]["x"][0] < 0 < figures["ranges"]["x"][1]
