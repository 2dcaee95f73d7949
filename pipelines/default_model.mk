# The bundled default model: Bandai-Namco dataset-2 -> features + captions -> momo train, in two stages:
# MDM's x0 prediction for X0_STEPS steps (run/), then v prediction started from those weights (v/; MODEL_CARD.md
# says why). Either stage resumes where it stopped (stage one is skipped once stage two has begun):
#   make -f pipelines/default_model.mk WORK=/path/to/work
# MIRROR=1 adds HumanML3D's left/right mirrored copies to the training data (the bundled model was trained without).
DATASET ?= ../shared/data/bandai-namco/dataset-2.tar.xz
WORK ?= build/default-model
X0_STEPS ?= 8250
STEPS ?= 40000
MIRROR ?=

all: x0
	if [ -f $(WORK)/v/state.pt ]; then \
	  momo train $(WORK)/features -o $(WORK)/v --resume --steps $(STEPS); \
	else \
	  momo train $(WORK)/features -o $(WORK)/v --config pipelines/default_model.json --prediction v \
	    --init $(WORK)/run/model --steps $(STEPS); \
	fi

x0: $(WORK)/features/.captioned
	if [ -f $(WORK)/v/state.pt ]; then \
	  echo "stage one done: $(WORK)/v exists"; \
	elif [ -f $(WORK)/run/state.pt ]; then \
	  momo train $(WORK)/features -o $(WORK)/run --resume --steps $(X0_STEPS); \
	else \
	  momo train $(WORK)/features -o $(WORK)/run --config pipelines/default_model.json --steps $(X0_STEPS); \
	fi

$(WORK)/bvh/.unpacked: $(DATASET)
	mkdir -p $(WORK)/bvh && tar -xJf $(DATASET) -C $(WORK)/bvh && touch $@

$(WORK)/features/.captioned: $(WORK)/bvh/.unpacked
	momo convert $(WORK)/bvh/data -o $(WORK)/features --jobs 2 $(if $(MIRROR),--mirror)
	python -m momo_tools.train.bandai_captions $(WORK)/features && touch $@

.PHONY: all x0
