# Every target bootstraps what it needs: `make test` and `make study-table2` work on a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
BUDGET ?= default
MODELS := $(wildcard modelica/*.mo)
FMUS   := $(patsubst modelica/%.mo,fmus/%.fmu,$(MODELS))

.PHONY: venv test fmu fmu-omc study-table2 bench clean

venv: $(STAMP)

# Reinstall when the dependency list changes; the editable install picks up code changes itself.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[fmu,dask,test]'
	touch $@

# pytest exits 5 when it collects no test; that is a broken selection, not a pass.
test: $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_ARGS); rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; fi; exit $$rc

fmu: $(STAMP)
	$(BIN)/python -m pyco.export $(MODELS) -o fmus

# For users with OpenModelica (untested here: no omc on these machines).
fmu-omc:
	cd modelica && omc build_omc.mos

study-table2: $(STAMP)
	@if [ -f studies/table2.py ]; then $(BIN)/python studies/table2.py --budget $(BUDGET); \
	 else echo "study-table2: not built yet (see the Table 2 issue)"; fi

bench: $(STAMP)
	$(BIN)/python studies/bench.py --budget $(BUDGET)

clean:
	rm -rf $(VENV) results .pytest_cache
