# Every target bootstraps what it needs: `make test` and `make study-table2` work on a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
BUDGET ?= default
MODELS := $(wildcard modelica/*.mo)
FMUS   := $(patsubst modelica/%.mo,fmus/%.fmu,$(MODELS))

.PHONY: venv test fmu fmu-omc study-table2 study-table2-inverted study-table4 study-table3 study-robustness \
        study-convergence tune bench mutation mutation-sample clean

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

# SOLVER=rk4:4 (or dopri5:1e-8) builds with another integrator inside fmi2DoStep (docs/solver.md),
# into build/fmus-rk4-4/ with the role files beside them, never over the committed DOPRI5 FMUs.
SOLVER  ?= dopri5
FMU_DIR ?= $(if $(filter dopri5,$(SOLVER)),fmus,build/fmus-$(subst :,-,$(SOLVER)))

fmu: $(STAMP)
	@if [ "$(SOLVER)" != dopri5 ] && [ "$(FMU_DIR)" = fmus ]; then \
	  echo "make fmu: SOLVER=$(SOLVER) would overwrite the committed DOPRI5 FMUs in fmus/; set FMU_DIR" >&2; exit 2; fi
	$(BIN)/python -m pyco.export $(MODELS) -o $(FMU_DIR) --solver $(SOLVER)
	test "$(FMU_DIR)" = fmus || cp fmus/*.toml $(FMU_DIR)/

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

# Tune a controller for any plant FMU from a study file (docs/tune.md); results/tune/<study>/ by default.
STUDY ?= studies/tune_pendulum.toml
tune: $(STAMP)
	$(BIN)/pyco tune $(STUDY) --budget $(BUDGET) $(TUNE_ARGS)

# Monte Carlo over the plant (controller model nominal): distributions of f1, f2, settling, failures
study-robustness: $(STAMP)
	$(BIN)/python studies/robustness.py --budget $(BUDGET) $(STUDY_ARGS)

# f1, f2 of the points at 0.25-5 ms against a continuous reference
study-convergence: $(STAMP)
	$(BIN)/python studies/convergence.py --budget $(BUDGET) $(STUDY_ARGS)

bench: $(STAMP)
	$(BIN)/python studies/bench.py --budget $(BUDGET) --scaling $(BENCH_ARGS)

# Mutation testing (docs/mutation.md): slow, not part of CI. mutmut mutates the core in mutants/,
# runs each mutant against the fast tests that call the mutated function (pyproject.toml
# [tool.mutmut]), at the lowest priority; then a score per module and the survivors go to
# results/mutation/report.md. MUTATION_KEEP=1 resumes from an earlier (interrupted) run's mutants/.
MUTATION_CHILDREN ?= 2
DEV_STAMP := $(VENV)/.installed-dev

$(DEV_STAMP): pyproject.toml $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[fmu,dask,test,dev]'
	touch $@

mutation: $(DEV_STAMP)
	test -n "$(MUTATION_KEEP)" || rm -rf mutants
	mkdir -p results/mutation
	start=$$(date +%s); nice -n 19 $(BIN)/mutmut run --max-children $(MUTATION_CHILDREN) > results/mutation/mutmut.log 2>&1; \
	  rc=$$?; echo "mutmut run: exit $$rc after $$(( $$(date +%s) - start )) s (log: results/mutation/mutmut.log)"
	$(BIN)/python tests/mutation_report.py --out results/mutation

# The same over a seeded random sample of every module (MUTATION_SAMPLE, default a tenth): the full
# scope takes hours here (docs/mutation.md). A first mutmut run of one mutant generates every
# mutant and the map of which tests call what; then the drawn ones run; the report estimates the
# whole scope's score from them with a 95 % interval (docs/mutation.md). MUTATION_CAP=N keeps at most
# the first N of each module's draw (a random sample still) for the modules whose mutants are slow.
MUTATION_SAMPLE ?= 0.10
MUTATION_SEED   ?= 20261215
MUTATION_CAP    ?=

mutation-sample: $(DEV_STAMP)
	test -n "$(MUTATION_KEEP)" || rm -rf mutants
	mkdir -p results/mutation
	nice -n 19 $(BIN)/mutmut run --max-children $(MUTATION_CHILDREN) "pyco.metrics.x_trapezoid__mutmut_1" \
	  > results/mutation/mutmut.log 2>&1 || { echo "mutmut failed: see results/mutation/mutmut.log" >&2; exit 1; }
	PYTHONPATH=tests $(BIN)/python tests/mutation_sample.py --fraction $(MUTATION_SAMPLE) --seed $(MUTATION_SEED) \
	  $(if $(MUTATION_CAP),--cap $(MUTATION_CAP)) --out results/mutation
	start=$$(date +%s); test ! -s results/mutation/sample.txt || nice -n 19 $(BIN)/mutmut run \
	  --max-children $(MUTATION_CHILDREN) $$(cat results/mutation/sample.txt) >> results/mutation/mutmut.log 2>&1; \
	  rc=$$?; echo "mutmut run: exit $$rc after $$(( $$(date +%s) - start )) s (log: results/mutation/mutmut.log)"
	$(BIN)/python tests/mutation_report.py --out results/mutation --sample results/mutation/sample.json

clean:
	rm -rf $(VENV) results .pytest_cache mutants
