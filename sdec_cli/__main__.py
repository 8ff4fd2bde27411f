"""Allow ``python -m sdec_cli``."""

from sdec_cli.cli import main

if __name__ == "__main__":
    main()
