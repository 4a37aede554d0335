from stiffcli.cli import run

if __name__ == "__main__":  # not when a worker process of compare --jobs imports it
    run()
