from stiffcli.cli import run

run()
