# Every target bootstraps what it needs: `make test` and `make study-table2` work on a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
BUDGET ?= default
MODELS := $(wildcard modelica/*.mo)
FMUS   := $(patsubst modelica/%.mo,fmus/%.fmu,$(MODELS))

.PHONY: venv test fmu fmu-omc study-table2 study-table2-inverted study-table4 study-table3 study-robustness \
        study-convergence bench clean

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

# e.g. make study-table2 STUDY_ARGS="--seeds 1,2,3,4,5 --readings errata,gradient"
study-table2: $(STAMP)
	$(BIN)/python studies/table2.py --budget $(BUDGET) $(STUDY_ARGS)

# the link above the joint (g = +9.81 in plant and model): u = 0 falls, control matters
study-table2-inverted: $(STAMP)
	$(BIN)/python studies/table2.py --budget $(BUDGET) --g 9.81 --out results/table2-inverted $(STUDY_ARGS)

# optimal samples, Figs. 4-6, the three estimators, Table 4
study-table4: $(STAMP)
	$(BIN)/python studies/table4.py --budget $(BUDGET) $(STUDY_ARGS)

# online estimation in the loop, Table 3, Figs. 13-17 (needs Table 4's estimators: built if missing
# or built at another budget)
study-table3: $(STAMP)
	$(BIN)/python -c "import json, sys; s = json.load(open('results/table4/summary.json')); \
	  sys.exit(s.get('budget') != '$(BUDGET)')" 2>/dev/null && test -f results/table4/estimators.pkl \
	  || $(MAKE) study-table4 BUDGET=$(BUDGET)
	$(BIN)/python studies/table3.py --budget $(BUDGET)

# Monte Carlo over the plant (controller model nominal): distributions of f1, f2, settling, failures
study-robustness: $(STAMP)
	$(BIN)/python studies/robustness.py --budget $(BUDGET) $(STUDY_ARGS)

# f1, f2 of the points at 0.25-5 ms against a continuous reference
study-convergence: $(STAMP)
	$(BIN)/python studies/convergence.py --budget $(BUDGET) $(STUDY_ARGS)

bench: $(STAMP)
	$(BIN)/python studies/bench.py --budget $(BUDGET)

clean:
	rm -rf $(VENV) results .pytest_cache
