"""Scripts that make committed data (each names what it writes and how to run it again)."""
