<edges>
    <edge id="WC" from="W" to="C" numLanes="2" speed="13.89"/>
    <edge id="CW" from="C" to="W" numLanes="2" speed="13.89"/>
    <edge id="EC" from="E" to="C" numLanes="2" speed="13.89"/>
    <edge id="CE" from="C" to="E" numLanes="2" speed="13.89"/>
    <edge id="SC" from="S" to="C" numLanes="2" speed="13.89"/>
    <edge id="CS" from="C" to="S" numLanes="2" speed="13.89"/>
</edges>
