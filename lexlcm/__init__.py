"""lexlcm: lexicon acquisition through object-oriented behaviour learning, on LCM."""

__version__ = "0.1.0"
