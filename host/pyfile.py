"""Import a Python module from a file path (a weights module a fit wrote)."""

import importlib.util
import os


def import_file(path):
    """The module the file at `path` defines, its `__name__` set to the path (errors
    name the file). FileNotFoundError (naming it) if there is no such file; what its
    code raises (SyntaxError for a corrupt file) propagates."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError("no weights module at %s" % path)
    name = "myohand_module_%d" % abs(hash(os.path.abspath(path)))     # one per file
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.__name__ = path
    return mod
