"""stiffcli: contact stiffness estimation from force-control logs (ASBA, COBA, ANNE, RLS)."""

__version__ = "0.1.0"

__all__ = ["__version__"]
