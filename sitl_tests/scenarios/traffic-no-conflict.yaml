# Issue 13: traffic that must cause no replan on the demo mission (see traffic-head-on.yaml):
# - WIDE: the same head-on intruder 1.5 km to the east, passing well clear (heard until it is
#   past: flying on, it would cross the mission's later legs);
# - STALE: the same intruder heard for 6 s from 60 s after arming, then silent (its track is
#   stale 5 s later, before a conflict would be due: a head-on one is due 35 s ahead, from
#   about 81 s);
# - own ship's ADS-B out heard back (echo) under its ICAO address 0xABCDEF, which the daemon's
#   configuration names (own_icao).
traffic:
  - {icao: 0x00A1DE, callsign: WIDE, start: [2551.6, -1123.4, 229.0],
     velocity: [-7.817, 18.411, 0.0], clock: armed, from_s: 85, to_s: 160}
  - {icao: 0x05A1E0, callsign: STALE, start: [1247.0, -1583.7, 229.0],
     velocity: [-7.817, 18.411, 0.0], clock: armed, from_s: 60, to_s: 66}
  - {icao: 0xABCDEF, callsign: OWNSHIP, echo: true, clock: armed, from_s: 1}
