#!/usr/bin/env bash
# Quick start, command 1: set up (first time only) and run the main job, the
# default headless tabletop exploration; extra arguments go to `scenex simulate`.
source "$(dirname "${BASH_SOURCE[0]}")/_setup.sh"
exec scenex simulate "$@"
