"""screens of the terminal UI."""
