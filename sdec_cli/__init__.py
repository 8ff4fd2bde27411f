"""sdec: a discrete element simulator for concrete after Hentz, Daudeville & Donze (2004)."""

__version__ = "0.1.0"
