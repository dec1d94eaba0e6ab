"""views of the terminal UI."""
