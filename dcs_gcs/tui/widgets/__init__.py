"""widgets of the terminal UI."""
