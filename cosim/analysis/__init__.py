"""Looking at results: figures, the KAN's functional decomposition, symbolic edge fits, ``explain``."""
