# The morpholander follower app, built by the Crazyflie firmware's out-of-tree build:
#   make CRAZYFLIE_BASE=/path/to/crazyflie-firmware RUN=../../runs/default && make cload
# RUN is the exported run folder: its policy.c and policy.h are copied into src/ first.
CRAZYFLIE_BASE ?= ../../../crazyflie-firmware
RUN ?= ../../runs/default

OOT_CONFIG := $(PWD)/app-config

include $(CRAZYFLIE_BASE)/tools/make/oot.mk

all: src/policy.c src/policy.h

src/policy.c src/policy.h: $(RUN)/policy.c $(RUN)/policy.h
	cp $(RUN)/policy.c $(RUN)/policy.h src/
