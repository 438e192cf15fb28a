"""Old module paths of lipcal, kept importable for one release with a deprecation warning.

``lipcal.flow`` is the same module object as ``lipcal.tracking.flow`` (not a copy), so
attributes set through either path are seen by both.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

MOVED = {
    "lipcal.video": "lipcal.tracking.video",
    "lipcal.face": "lipcal.tracking.face",
    "lipcal.flow": "lipcal.tracking.flow",
    "lipcal.flow_torch": "lipcal.tracking.flow_torch",
    "lipcal.track": "lipcal.tracking.track",
    "lipcal.viscoelastic": "lipcal.model.viscoelastic",
    "lipcal.force": "lipcal.model.force",
    "lipcal.strategy": "lipcal.model.strategy",
}
"""Old module name -> where the module lives now."""


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.machinery.ModuleSpec(fullname, self)
        return None

    def create_module(self, spec):
        new = MOVED[spec.name]
        warnings.warn(f"{spec.name} moved to {new}; the old path goes in the next release",
                      DeprecationWarning, stacklevel=2)
        return importlib.import_module(new)

    def exec_module(self, module):
        pass


def install():
    """Put the alias finder first on :data:`sys.meta_path` (once), ahead of stale files of an old install."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.insert(0, _Alias())
