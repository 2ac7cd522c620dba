"""`python -m caiman.cli` (sweeps and tests spawn it so)."""

from caiman.cli import main

if __name__ == "__main__":
    main()
