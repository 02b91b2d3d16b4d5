"""``python -m armik_pin`` runs the command-line tool."""

from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
