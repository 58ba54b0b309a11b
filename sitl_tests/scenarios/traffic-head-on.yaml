# Issue 13: an ADS-B intruder head-on on the demo mission's leg w2 -> w3 (items 4 -> 5), where
# own ship is from about 78 s to 142 s after arming (at 23 m/s, near (778, -479, 229) at 120 s).
# Heard from 85 s after arming, 20 m/s, at own ship's altitude: it reaches own ship's planned
# position at 120 s. Times count from the vehicle's first arming (clock: armed).
traffic:
  - {icao: 0xC0FFEE, callsign: HEADON, start: [1051.6, -1123.4, 229.0],
     velocity: [-7.817, 18.411, 0.0], clock: armed, from_s: 85}
