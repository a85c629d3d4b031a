"""The packages' public faces: every name they list resolves to the object of the module that holds it,
an unlisted name is an AttributeError, and naming a package imports none of its modules."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest

FACES = ("terrain_mapping.run", "terrain_mapping.report", "terrain_mapping.tiles", "terrain_mapping.sortie",
         "terrain_mapping.sweep")


@pytest.mark.parametrize("package", FACES)
def test_every_name_of_a_face_is_the_object_of_its_module(package):
    face = importlib.import_module(package)
    assert face.__all__, package
    for name in face.__all__:
        value = getattr(face, name)
        assert getattr(value, "__module__", "").startswith(package + "."), (name, value)
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        face.not_a_name  # noqa: B018


def test_naming_a_package_imports_none_of_its_modules():
    probe = ("import json, sys\n"
             f"for p in {list(FACES)!r}: __import__(p)\n"
             "print(json.dumps(sorted(m for m in sys.modules if m.count('.') >= 2 and m.split('.')[1] in "
             "('run', 'report', 'tiles', 'sortie', 'sweep'))))\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         timeout=120)
    assert json.loads(out.stdout) == []


def test_a_face_lists_only_the_imports_under_type_checking():
    from terrain_mapping.domain.lazy_face import face_exports

    source = ("from typing import TYPE_CHECKING\nimport os\nfrom pkg.a import Early\n"
              "if TYPE_CHECKING:\n    from pkg.b import One as One, two\n"
              "    from pkg.c import Three as Three\n"
              "    import pkg.d\n    from . import relative\n"
              "if other:\n    from pkg.e import Hidden\n")
    assert face_exports(source) == {"One": "pkg.b", "two": "pkg.b", "Three": "pkg.c"}
