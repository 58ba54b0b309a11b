# Issue 13: an ADS-B intruder heard late ("pop-up"), crossing the demo mission's leg w2 -> w3
# (see traffic-head-on.yaml: own ship near (778, -479, 229) at 120 s after arming, flying
# south-south-east at about 23 m/s) from its left at 30 m/s, first heard 14 s before it
# reaches own ship's planned position at 120 s, at own ship's altitude: too late for any
# change of the path ahead, so the replanner falls back (LOITER where own ship is, which
# keeps it short of the intruder's line) and resumes the mission in AUTO once it is past.
traffic:
  - {icao: 0x0BADA5, callsign: POPUP, start: [1164.8, -314.8, 229.0],
     velocity: [-27.63, -11.73, 0.0], clock: armed, from_s: 106, to_s: 170}
