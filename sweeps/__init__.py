"""The bundled sweeps: ``<name>.toml`` describes one robustness study (``slung-drake sweep``).

pyproject.toml installs this folder as the package ``slung_drake.sweeps`` (its TOML files as
package data), as it does ``scenarios/``, so :func:`slung_drake.sweep.spec.bundled_sweeps`
finds them with ``importlib.resources`` in an editable install and in a wheel alike.
"""
