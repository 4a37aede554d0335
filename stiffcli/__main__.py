from stiffcli.cli import main

main()
