"""What a Result says: torsional events (events.py), the stability map, the load spectrum,
per-wheelset tables and the figures. Never runs a simulation."""
