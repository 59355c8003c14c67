<?xml version="1.0" encoding="UTF-8"?>
<!-- Lane 0 (right) carries right turns and straight on, lane 1 (left) is a left-turn lane.
     With an exclusive left lane netconvert's program has four greens: N-S through (with
     permissive lefts), N-S protected left, E-W through, E-W protected left (3 s yellow each). -->
<connections>
    <connection from="N2C" to="C2W" fromLane="0" toLane="0"/>
    <connection from="N2C" to="C2S" fromLane="0" toLane="0"/>
    <connection from="N2C" to="C2E" fromLane="1" toLane="1"/>
    <connection from="E2C" to="C2N" fromLane="0" toLane="0"/>
    <connection from="E2C" to="C2W" fromLane="0" toLane="0"/>
    <connection from="E2C" to="C2S" fromLane="1" toLane="1"/>
    <connection from="S2C" to="C2E" fromLane="0" toLane="0"/>
    <connection from="S2C" to="C2N" fromLane="0" toLane="0"/>
    <connection from="S2C" to="C2W" fromLane="1" toLane="1"/>
    <connection from="W2C" to="C2S" fromLane="0" toLane="0"/>
    <connection from="W2C" to="C2E" fromLane="0" toLane="0"/>
    <connection from="W2C" to="C2N" fromLane="1" toLane="1"/>
</connections>
