from cohesion_sa import __version__
from cohesion_sa.cli import main


def test_version_and_unknown_command(capsys):
    assert main(["version"]) == 0
    assert capsys.readouterr().out.strip() == __version__
    assert main(["no-such-command"]) == 2
    assert "No such command" in capsys.readouterr().err
