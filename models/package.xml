<?xml version="1.0"?>
<package format="2">
  <name>dwellcam</name>
  <version>0.1.0</version>
  <description>SDFormat models of the SPRK Stewart platform, the silicone phantom and its foreign bodies.</description>
  <maintainer email="dwellcam@example.org">dwellcam</maintainer>
  <license>BSD-3-Clause</license>
</package>
