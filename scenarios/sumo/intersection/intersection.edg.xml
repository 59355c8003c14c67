<?xml version="1.0" encoding="UTF-8"?>
<!-- Two lanes each way, 50 km/h. Incoming edges are <arm>2C, outgoing C2<arm>
     (N2C runs from the north node to the centre). -->
<edges>
    <edge id="N2C" from="N" to="C" numLanes="2" speed="13.89"/>
    <edge id="C2N" from="C" to="N" numLanes="2" speed="13.89"/>
    <edge id="E2C" from="E" to="C" numLanes="2" speed="13.89"/>
    <edge id="C2E" from="C" to="E" numLanes="2" speed="13.89"/>
    <edge id="S2C" from="S" to="C" numLanes="2" speed="13.89"/>
    <edge id="C2S" from="C" to="S" numLanes="2" speed="13.89"/>
    <edge id="W2C" from="W" to="C" numLanes="2" speed="13.89"/>
    <edge id="C2W" from="C" to="W" numLanes="2" speed="13.89"/>
</edges>
