<?xml version="1.0" encoding="UTF-8"?>
<!-- One lane each way, 50 km/h. The north-south road is the major one (priority 2), east-west
     the minor one (priority 1). Incoming edges are <arm>2C, outgoing C2<arm>. -->
<edges>
    <edge id="N2C" from="N" to="C" numLanes="1" speed="13.89" priority="2"/>
    <edge id="C2N" from="C" to="N" numLanes="1" speed="13.89" priority="2"/>
    <edge id="S2C" from="S" to="C" numLanes="1" speed="13.89" priority="2"/>
    <edge id="C2S" from="C" to="S" numLanes="1" speed="13.89" priority="2"/>
    <edge id="E2C" from="E" to="C" numLanes="1" speed="13.89" priority="1"/>
    <edge id="C2E" from="C" to="E" numLanes="1" speed="13.89" priority="1"/>
    <edge id="W2C" from="W" to="C" numLanes="1" speed="13.89" priority="1"/>
    <edge id="C2W" from="C" to="W" numLanes="1" speed="13.89" priority="1"/>
</edges>
