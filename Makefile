# granval: make-style entry points. `make demo` is the main job on the small default scene, `make test` the tests.
PYTHON ?= python3
PIP ?= $(PYTHON) -m pip
RUNS ?= runs

.PHONY: install install-liggghts demo test clean

install:
	$(PIP) install -q -e '.[test]'

# LIGGGHTS (Debian's 3.8.0) is the second engine; the tests need it.
install-liggghts:
	@command -v liggghts >/dev/null || (apt-get update -qq && apt-get install -y -qq --no-install-recommends liggghts)

demo: install install-liggghts
	granval plan scenes/bounce.toml
	granval run scenes/bounce.toml --engine numba --out $(RUNS)/bounce.numba.h5
	granval run scenes/bounce.toml --engine liggghts --out $(RUNS)/bounce.liggghts.h5

test: install install-liggghts
	$(PYTHON) -m pytest -q

clean:
	rm -rf $(RUNS) reports/build
