"""File IO: the only place in pastel_core that touches the file system."""
