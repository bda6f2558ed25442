"""Command-line front end of haptic-pin (click)."""
