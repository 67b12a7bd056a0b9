"""The argparse mains behind scripts/ (each script is a two-line entry point)."""
