<?xml version="1.0"?>
<package format="2">
  <name>tbas_drake</name>
  <version>0.1.0</version>
  <description>Models for tbas-drake: planar arm, table, target, blinder, distractor.</description>
  <maintainer email="tbas-drake@example.org">tbas-drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
