<?xml version="1.0" encoding="UTF-8"?>
<!-- A single signalised four-arm intersection: junction C at the origin, arms of 200 m.
     Built by the SUMO adapter with netconvert (network.nodes/edges/connections). -->
<nodes>
    <node id="C" x="0.0" y="0.0" type="traffic_light"/>
    <node id="N" x="0.0" y="200.0" type="priority"/>
    <node id="E" x="200.0" y="0.0" type="priority"/>
    <node id="S" x="0.0" y="-200.0" type="priority"/>
    <node id="W" x="-200.0" y="0.0" type="priority"/>
</nodes>
