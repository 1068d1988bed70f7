"""What a user writes: the vehicle (parameters.py), its wheelset layout (layout.py) and the
scenario (scenario.py) read from TOML, validated, with dotted overrides; the shipped files in
data/. No physics beyond checking the input (docs/internals.md)."""
