# Convert a folder of motion files into a HumanML3D-layout folder; re-runs only convert what changed.
#   make -f pipelines/convert.mk SRC=examples/cmu OUT=data/cmu JOBS=2
SRC ?= examples/cmu
OUT ?= data/$(notdir $(SRC))
JOBS ?= 2
SOURCES := $(wildcard $(SRC)/*.bvh $(SRC)/*.bvh.gz $(SRC)/*.npz)

.PHONY: all
all: $(OUT)/.converted

$(OUT)/.converted: $(SOURCES)
	momo convert $(SRC) -o $(OUT) --mirror --jobs $(JOBS)
	touch $@
