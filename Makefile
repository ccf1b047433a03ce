# Every target sets up what it needs: a fresh clone needs only python3 (3.11 or newer), make and
# gcc; everything else, the third-party engines' native libraries included, comes from PyPI into
# .venv/, and `make test` has .ci/tools.sh install valgrind, Java 17 and Maven (as root).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

FMU_SOURCES := $(wildcard fmus/*.py fmus/*/*.py fmus/native/*.c fmus/native/*.h fmus/native/fmi2/*.h) \
               validation/controller_gains.json
BLOCKS := controller dac amplifier valve motor structure
FMUS := $(BLOCKS:%=build/fmus/%.fmu) build/fmus/variants/valve_measured.fmu
SSP := build/antenna_servo.ssp

.PHONY: all venv fmus ssp run test bench validate fuzz clean

all: fmus

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $@

venv: $(STAMP)

fmus: $(STAMP) $(FMUS)

$(FMUS) &: $(FMU_SOURCES) $(STAMP)
	$(PY) -m fmus.build --out build/fmus

test: fmus $(SSP)
	.ci/tools.sh
	$(PY) -m pytest -q

clean:
	rm -rf build results

# ---- system package (ssp/) -------------------------------------------------
SSP_SOURCES := $(wildcard ssp/*.py ssp/*.xml ssp/*.ssv ssp/*.ssd) validation/controller_gains.json

ssp: $(SSP)

$(SSP): $(FMUS) $(SSP_SOURCES)
	$(PY) -m ssp.build --fmus build/fmus --out $(SSP)

# ---- the paper's limit-cycle case (orchestrator/) ---------------------------
run: $(SSP)
	$(PY) -m orchestrator run $(SSP) --parameter-set az --stop-time 40 \
	    --input position_command=step:3counts@0 \
	    --csv results/limit_cycle_az.csv --plot results/limit_cycle_az.png --summary

# the same FMUs and package on pythonfmu's stock binary: the benchmarks' baseline
STOCK_SSP := build/antenna_servo_stock.ssp
$(STOCK_SSP): $(FMU_SOURCES) $(SSP_SOURCES) $(STAMP)
	$(PY) -m fmus.build --binary stock --out build/fmus_stock
	$(PY) -m ssp.build --fmus build/fmus_stock --out $@

bench: $(SSP) $(STOCK_SSP)
	$(PY) -m bench

# many more mutated inputs than the test suite runs (SEED=n CASES=n to vary)
fuzz: fmus
	$(PY) -m tests.fuzz_inputs --cases $${CASES:-20000} --seed $${SEED:-1}

# ---- validation (validation/): cross-checks, controller design, report -------
validate: $(SSP)
	$(PY) -m validation --out results/validation
