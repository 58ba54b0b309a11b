home: {lat: 95.0, lon: 8.5, alt: 500}
