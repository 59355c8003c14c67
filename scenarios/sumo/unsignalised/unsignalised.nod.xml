<?xml version="1.0" encoding="UTF-8"?>
<!-- An unsignalised four-arm junction: junction C at the origin (a priority junction: the
     north-south road has the right of way, east-west traffic yields), arms of 200 m.
     Built by the SUMO adapter with netconvert (network.nodes/edges). -->
<nodes>
    <node id="C" x="0.0" y="0.0" type="priority"/>
    <node id="N" x="0.0" y="200.0" type="priority"/>
    <node id="E" x="200.0" y="0.0" type="priority"/>
    <node id="S" x="0.0" y="-200.0" type="priority"/>
    <node id="W" x="-200.0" y="0.0" type="priority"/>
</nodes>
