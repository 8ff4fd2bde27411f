# Split Hopkinson pressure bar at the paper's three strain rates (Hentz et al. 2004, Figs. 14-16):
#
#   make -C decks -j3          runs/hopkinson-350, runs/hopkinson-500, runs/hopkinson-700
#   make -C decks -j3 plot     the same, then `sdec plot` on each (forces.png, stress_strain.png...)
#
# Brazilian splitting test against direct tension, same calibrated material (docs/brazilian.md):
#
#   make -C decks -j2 brazilian   runs/brazilian-{1,2,3} (brazilian.toml, seeds 1 2 3) and
#                                 runs/tension-gauge-{1,2,3} (compression-calibrated.toml in
#                                 gauge-controlled tension), then prints f_ct, f_t, f_ct / f_t
#
# Size effect of notched beams in three-point bending, free rotations (docs/bending.md):
#
#   make -C decks bending         runs/bending-{10,20,40}-{1,2,3} (bending.toml at d = 10, 20,
#                                 40 mm, b 20 mm, L 4.5 d, S 4 d, a_0 d/3, the same elements;
#                                 seeds 1 2 3), then the fit of Bazant's law and its figure
#                                 runs/bending-size-effect.png (size_effect.py)
#
# Spalling test at three strain rates, about 30, 60 and 115 1/s (docs/spalling.md):
#
#   make -C decks spalling        runs/spalling/ (a batch over loading.pulse_duration: the
#                                 pulse's fall), results.csv, then rear_velocity.png of each
#                                 run, Novikov's spall strength and the tension measured at the
#                                 spall plane against the pulse duration
#
# Variables: PYTHON (python3), SDEC (sdec if installed, else $(PYTHON) -m sdec_cli), RUNS (../runs),
# RATES (350 500 700, in 1/s), SEEDS (1 2 3, brazilian and bending), DEPTHS (10 20 40, in mm, bending), SET (more overrides, e.g. SET="--set loading.bars=true"),
# THREADS (1: numba threads per run, since make -j runs several side by side; 0 every core).
# A run folder is complete when its summary.toml exists (written last, atomically), so an
# interrupted or failed run is redone by the next `make`.

PYTHON ?= python3
SDEC ?= $(if $(shell command -v sdec 2>/dev/null),sdec,$(PYTHON) -m sdec_cli)
RUNS ?= ../runs
RATES ?= 350 500 700
SEEDS ?= 1 2 3
SET ?=
THREADS ?= 1
DECK := hopkinson.toml
export PYTHONPATH := $(abspath ..)$(if $(PYTHONPATH),:$(PYTHONPATH))

SUMMARIES := $(foreach r,$(RATES),$(RUNS)/hopkinson-$(r)/summary.toml)
FIGURES := $(foreach r,$(RATES),$(RUNS)/hopkinson-$(r)/forces.png)
PACKING := $(RUNS)/.hopkinson-packing

.PHONY: all hopkinson plot brazilian
all: hopkinson
hopkinson: $(SUMMARIES)
plot: $(FIGURES)

# build (and cache) the packing once, so the parallel runs do not all pack it
$(PACKING): $(DECK)
	@mkdir -p $(RUNS)
	$(SDEC) check $(DECK) $(SET) > /dev/null
	@touch $@

$(RUNS)/hopkinson-%/summary.toml: $(DECK) $(PACKING)
	$(SDEC) run $(DECK) -o $(RUNS)/hopkinson-$* --force --quiet --set run.threads=$(THREADS) --set loading.strain_rate=$* $(SET)

$(RUNS)/hopkinson-%/forces.png: $(RUNS)/hopkinson-%/summary.toml
	$(SDEC) plot $(RUNS)/hopkinson-$* > /dev/null

# Triaxial series with the calibrated material: sigma_3 = 0, 2.5, 5, 10 MPa (0-20 % of sigma_c)
#   make -C decks -j2 triaxial        runs/triaxial-0 ... runs/triaxial-10000000
PRESSURES ?= 0 2500000 5000000 10000000
TRIAXIAL := $(foreach p,$(PRESSURES),$(RUNS)/triaxial-$(p)/summary.toml)
.PHONY: triaxial
triaxial: $(TRIAXIAL)
$(RUNS)/triaxial-%/summary.toml: triaxial.toml
	$(SDEC) run triaxial.toml -o $(RUNS)/triaxial-$* --force --quiet --set run.threads=$(THREADS) --set loading.confining_pressure=$* $(SET)

# Cyclic compression with the calibrated material: runs/cyclic, then its figures
.PHONY: cyclic
cyclic: $(RUNS)/cyclic/summary.toml
$(RUNS)/cyclic/summary.toml: cyclic.toml
	$(SDEC) run cyclic.toml -o $(RUNS)/cyclic --force --quiet --set run.threads=$(THREADS) $(SET)
	$(SDEC) plot $(RUNS)/cyclic > /dev/null

# ---- Brazilian splitting test and direct tension, seeds $(SEEDS) ------------------------------
SPLIT := $(foreach s,$(SEEDS),$(RUNS)/brazilian-$(s)/summary.toml)
DIRECT := $(foreach s,$(SEEDS),$(RUNS)/tension-gauge-$(s)/summary.toml)
TENSION_SET := --set loading.programme=tension --set loading.control='"gauge"' \
	--set loading.stop_post_peak=0.05 --set loading.stop_strain=0.01

brazilian: $(SPLIT) $(DIRECT)
	@for s in $(SEEDS); do $(PYTHON) -c 'import sys, tomllib; \
	r = [tomllib.load(open(p, "rb"))["result"]["peak_stress_Pa"] / 1e6 for p in sys.argv[2:]]; \
	print(f"seed {sys.argv[1]}: f_ct {r[0]:.3f} MPa  f_t {r[1]:.3f} MPa  f_ct/f_t {r[0] / r[1]:.3f}")' \
	$$s $(RUNS)/brazilian-$$s/summary.toml $(RUNS)/tension-gauge-$$s/summary.toml; done

$(RUNS)/brazilian-%/summary.toml: brazilian.toml
	@mkdir -p $(RUNS)
	$(SDEC) run brazilian.toml -o $(RUNS)/brazilian-$* --force --quiet --set run.threads=$(THREADS) --set run.seed=$* $(SET)

$(RUNS)/tension-gauge-%/summary.toml: compression-calibrated.toml
	@mkdir -p $(RUNS)
	$(SDEC) run compression-calibrated.toml -o $(RUNS)/tension-gauge-$* --force --quiet --set run.threads=$(THREADS) \
		--set run.seed=$* $(TENSION_SET) $(SET)

# ---- Notched beams d = DEPTHS mm (b 20 mm), seeds $(SEEDS): Bazant's size effect ------------
# geometrically similar in the plane (L 4.5 d, S 4 d, a_0 d/3: the deck's), 20 mm wide (a
# 10 mm deep beam 10 mm wide does not pack at the deck's compacity); the servo's time constant
# scales with d (0.4 ms at 20 mm); stopped at 0.7 of the peak or a CMOD of 0.002 d (twice
# the CMOD at the peak of the smallest beam; the peak is what the fit takes); one run at a time is enough for 2 cores (the 40 mm beam: ~37 000 elements)
DEPTHS ?= 10 20 40
BEAMS := $(foreach d,$(DEPTHS),$(foreach s,$(SEEDS),$(RUNS)/bending-$(d)-$(s)/summary.toml))
BEND_SET := --set material.rotations=free --set loading.stop_post_peak=0.7 \
	--set loading.stop_strain=0.002 \
	--set specimen.depth=0.02

.PHONY: bending
bending: $(BEAMS)
	$(PYTHON) size_effect.py --figure $(RUNS)/bending-size-effect.png $(dir $(BEAMS))

$(RUNS)/bending-%/summary.toml: bending.toml
	@mkdir -p $(RUNS)
	d=$(word 1,$(subst -, ,$*)); s=$(word 2,$(subst -, ,$*)); \
	$(SDEC) run bending.toml -o $(RUNS)/bending-$* --force --quiet --set run.threads=$(THREADS) \
		--set run.seed=$$s --set specimen.height=$$(awk "BEGIN{print $$d/1000}") \
		--set specimen.width=$$(awk "BEGIN{print 4.5*$$d/1000}") \
		--set loading.control_time=$$(awk "BEGIN{print 0.02*$$d/1000}") $(BEND_SET) $(SET)

# ---- Spalling test: three falls of the pulse, three strain rates (docs/spalling.md) -----------
# SPALL_PULSES: loading.pulse_duration values (rise 6 us: falls of 15.7, 7.9, 4.1 us);
# WORKERS: jobs at a time (1: one after the other in this process)
SPALL_PULSES ?= 21.7e-6,13.9e-6,10.1e-6
WORKERS ?= 1
.PHONY: spalling
spalling: $(RUNS)/spalling/results.csv
$(RUNS)/spalling/results.csv: spalling.toml
	@mkdir -p $(RUNS)
	$(SDEC) batch spalling.toml --grid loading.pulse_duration=$(SPALL_PULSES) -o $(RUNS)/spalling --workers $(WORKERS) --quiet $(SET)
	for d in $(RUNS)/spalling/*/; do if [ -f $$d/summary.toml ]; then $(SDEC) plot $$d > /dev/null; fi; done
	$(SDEC) plot $(RUNS)/spalling --x loading.pulse_duration --y result.spall_strength_Pa > /dev/null
	$(SDEC) plot $(RUNS)/spalling --x loading.pulse_duration --y result.spall_plane_stress_Pa > /dev/null
