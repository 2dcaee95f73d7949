# The bundled default model: Bandai-Namco dataset-2 -> features + captions -> momo train.
#   make -f pipelines/default_model.mk WORK=/path/to/work            (resumes the run when it exists)
DATASET ?= ../shared/data/bandai-namco/dataset-2.tar.xz
WORK ?= build/default-model
STEPS ?= 40000

all: $(WORK)/features/.captioned
	if [ -f $(WORK)/run/state.pt ]; then \
	  momo train $(WORK)/features -o $(WORK)/run --resume --steps $(STEPS); \
	else \
	  momo train $(WORK)/features -o $(WORK)/run --config pipelines/default_model.json --steps $(STEPS); \
	fi

$(WORK)/bvh/.unpacked: $(DATASET)
	mkdir -p $(WORK)/bvh && tar -xJf $(DATASET) -C $(WORK)/bvh && touch $@

$(WORK)/features/.captioned: $(WORK)/bvh/.unpacked
	momo convert $(WORK)/bvh/data -o $(WORK)/features --jobs 2
	python -m momo_tools.train.bandai_captions $(WORK)/features && touch $@

.PHONY: all
