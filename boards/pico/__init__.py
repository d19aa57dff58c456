"""Board support: see pins.py (wiring) and hal.py."""
