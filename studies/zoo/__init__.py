"""The model zoo: trained weights committed under ``models/`` (``store``), built and checked by
``python -m studies.zoo`` (``build``, ``status``, ``canaries``)."""

from .store import DEFAULT_ZOO, MANIFEST_FORMAT, Zoo, ZooEntry, ZooIntegrityError, ZooSlot

__all__ = ["DEFAULT_ZOO", "MANIFEST_FORMAT", "Zoo", "ZooEntry", "ZooIntegrityError", "ZooSlot"]
