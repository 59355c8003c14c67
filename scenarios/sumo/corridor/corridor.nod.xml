<nodes>
    <node id="W" x="0.0" y="0.0" type="priority"/>
    <node id="J1" x="200.0" y="0.0" type="traffic_light"/>
    <node id="J2" x="450.0" y="0.0" type="traffic_light"/>
    <node id="J3" x="700.0" y="0.0" type="traffic_light"/>
    <node id="E" x="900.0" y="0.0" type="priority"/>
    <node id="N1" x="200.0" y="150.0" type="priority"/>
    <node id="S1" x="200.0" y="-150.0" type="priority"/>
    <node id="N2" x="450.0" y="150.0" type="priority"/>
    <node id="S2" x="450.0" y="-150.0" type="priority"/>
    <node id="N3" x="700.0" y="150.0" type="priority"/>
    <node id="S3" x="700.0" y="-150.0" type="priority"/>
</nodes>
