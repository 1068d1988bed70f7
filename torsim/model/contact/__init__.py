"""The wheel–rail contact: the patch, Polach's law and the conditions (patch.py), the law
protocol and the registry by name (laws.py), and the laws beside Polach's (creep_laws.py)."""
