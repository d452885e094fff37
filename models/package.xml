<?xml version="1.0"?>
<package format="2">
  <name>grounded_goals</name>
  <version>0.1.0</version>
  <description>Models of the grounded-goals tabletop world: the humanoid, the furniture and the objects.</description>
  <maintainer email="dev@grounded-goals.invalid">grounded-goals</maintainer>
  <license>BSD-3-Clause</license>
</package>
