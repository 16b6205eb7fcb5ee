"""The COSMOS grammar, installed as the package ``cosmos.grammar``."""
