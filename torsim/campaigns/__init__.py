"""Parameterised campaigns that mirror torsional test rides; results land in the store."""
