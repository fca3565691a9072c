<?xml version="1.0"?>
<!-- Lets Drake resolve package://scenex/... to this folder (offline; no remote packages). -->
<package format="2">
  <name>scenex</name>
  <version>0.1.0</version>
  <description>Models authored for scenex_drake from primitive shapes: KUKA LBR iiwa 14,
    a three-finger hand after the Schunk SDH-2, a pan-tilt stereo head, a table.</description>
  <maintainer email="scenex@example.invalid">scenex_drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
